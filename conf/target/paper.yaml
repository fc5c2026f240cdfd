# Target as the paper writes it (eq. 2): exp(-eps * d^2), d in metres.
form: paper
eps: 10.0
