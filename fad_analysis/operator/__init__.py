"""Who is at the handles: the operator's arm identified from a recorded perturbation run.

    arm_impedance   the arm's impedance as the graph samples it, and its derivatives
    spectra         the recorded force and position at the multisine's lines, with noise
    fit             the grid and maximum-likelihood fit, covariance, confounded pairs
    margins         that operator's stability margins on this device, with their spread
    report          a bag in, the JSON contract of `fad-analysis identify` out

Pure: numpy and scipy, no ROS. The perturbation itself is `fad_core.perturbation`.
"""
