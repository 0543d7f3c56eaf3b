# The paper's task sequence: every period's task drawn i.i.d. from the environment's distribution.
kind: iid
num_periods: null             # T; null: the rows of tasks_file, else 50 (the paper's)
tasks_file: null              # a .npy or .csv of shape [T, task_dim] used instead of sampling
label_column: false           # the tasks file's last column is each period's task label (an integer)
