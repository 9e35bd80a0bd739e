description: "`operator_swap` with the K_A governor (run with --bag), as `cocontraction_governed`. In the governed scheme the windows after the swap (its growing free mode taken away) gave K_A 50.45 from 12.5 s, 2.5 s after the swap, and 57.0 from 19.5 s; no safe state; the true growth +0.447 1/s from the swap until the new gain, then -0.852"
base: operator_swap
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
