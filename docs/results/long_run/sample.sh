#!/bin/bash
# Samples a running run every 10 s: unix time, periods done, checkpoint.pt bytes, the process's
# resident memory (kB), the bytes it has written so far (wchar), the bytes of its packs.
# bash sample.sh <run dir> <samples file>, started once the run is going.
dir=$1; out=$2
while true; do
  pid=$(pgrep -f "hydra.run.dir=$dir" | head -1)
  [ -z "$pid" ] && { sleep 5; pid=$(pgrep -f "hydra.run.dir=$dir" | head -1); [ -z "$pid" ] && break; }
  done=$(python3 -c "import json;print(json.load(open('$dir/summary.json'))['periods_done'])" 2>/dev/null)
  ck=$(stat -c %s $dir/checkpoint.pt 2>/dev/null)
  rss=$(grep VmRSS /proc/$pid/status 2>/dev/null | awk '{print $2}')
  wrote=$(grep wchar /proc/$pid/io 2>/dev/null | awk '{print $2}')
  packs=$(cat $dir/chunks.*.pack 2>/dev/null | wc -c)
  echo "$(date +%s) ${done:-0} ${ck:-0} ${rss:-0} ${wrote:-0} ${packs:-0}" >> $out
  sleep 10
done
