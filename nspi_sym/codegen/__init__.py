"""Code generation: C for the hierarchy's functions, lane-parallel kernels and exported projects."""
