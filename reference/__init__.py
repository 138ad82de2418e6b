"""mcdem.reference: scikit-fem single-sphere FEM, influence kernels and the nonlocal
quasi-static packing solver that verify and calibrate the engine."""
