description: "`cocontraction` with the K_A governor (run with --bag): a 20 N rms multisine (1 s periods, 1-20 Hz) from 3 s, 2 s windows every 0.5 s, sigma_min 0.5 1/s, no pulse, 20 s. In the governed scheme K_A went 125 -> 145.2 from 10.0 s, 162.4 from 13.0 s, 172.4 from 16.0 s, no safe state, the true growth never above 0. A decision and its window's fit cost 0.1-0.6 s of CPU (2026-12-25): lockstep waits for each"
base: cocontraction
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
