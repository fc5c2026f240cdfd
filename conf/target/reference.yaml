# Target of the original implementation: exp(-(eps * d / max d)^2), per keypoint column.
form: reference
eps: 10.0
