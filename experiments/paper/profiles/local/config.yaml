# snakemake --profile experiments/paper/profiles/local   (make paper)
cores: 2
rerun-incomplete: true      # an interrupted training resumes from its checkpoint.pt
rerun-triggers: [mtime]     # a code or parameter change never retrains a finished policy
keep-going: true
printshellcmds: false
show-failed-logs: true
