# K tasks drawn once, visited in turn: 0, 1, ..., K-1, 0, 1, ...
defaults:
  - recurring
  - _self_
kind: cyclic
order: cyclic
