# grad_{x_target} phi_source: the gradient of the source agent's potential with respect to the
# state x_target = [p; q] of the target agent (positions then Euler angles).
uint32 target
float64[6] grad
