# snakemake --profile experiments/paper/profiles/slurm --config device=cuda
# Needs the SLURM executor plugin: pip install -e '.[slurm]'. Every (method, seed) policy is
# one job with one GPU; evaluations and data steps run on CPU nodes. Set your account and
# partitions below (or with --default-resources / --set-resources on the command line).
executor: slurm
jobs: 64
latency-wait: 60
rerun-incomplete: true
rerun-triggers: [mtime]
keep-going: true
default-resources:
  slurm_account: "your_account"
  slurm_partition: "cpu"
  runtime: 60
  mem_mb: 4000
set-resources:
  train:
    slurm_partition: "gpu"
    gpu: 1
    runtime: 240
    mem_mb: 16000
  proxy:
    slurm_partition: "gpu"
    gpu: 1
    runtime: 240
    mem_mb: 16000
  evaluate:
    runtime: 120
