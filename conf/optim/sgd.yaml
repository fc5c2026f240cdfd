# The paper's optimiser: SGD, lr 0.01, momentum 0.9.
optimizer:
  _target_: torch.optim.SGD
  _partial_: true
  lr: 0.01
  momentum: 0.9
  weight_decay: 0.0
scheduler: null
