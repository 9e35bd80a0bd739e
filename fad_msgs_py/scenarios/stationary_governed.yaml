description: "`stationary` with the K_A governor (run with --bag), as `cocontraction_governed`: in the governed scheme the request K_A 125 stood for all 20 s (28 of 29 growth intervals at 125 held the true -1.152 1/s)"
base: stationary
pulse_force: 0.0
perturb_rms: 20.0
perturb_start: 3.0
perturb_period: 1.0
perturb_low_hz: 1.0
perturb_high_hz: 20.0
perturb_lines: 20
noise_force: 0.05
noise_position: 0.00001
track_every: 0.5
track_window: 2.0
governor: true
sigma_min: 0.5
duration: 20.0
