# Data-parallel on several devices. CPU test: trainer=ddp trainer.accelerator=cpu trainer.devices=2
defaults:
  - default
strategy: ddp
accelerator: auto
devices: 2
num_nodes: 1
sync_batchnorm: false    # true on GPUs (torch supports SyncBatchNorm only there)
use_distributed_sampler: true
