description: "The paper's operator co-contracts from 8 s to 12 s (G_p 2 -> 3.2, G_v 0.3 -> 0.7 s, K 4 -> 6.5 N m/rad, B 0.89 -> 1.6 N m s/rad): at the fixed K_A = 125, 1 kHz, the sampled loop's growth goes from -1.152 to +0.805 1/s, crossing 0 at 10.5 s; after it only K_A 143.9 to 2806 is stable (`fad-analysis sampled --max-gain`). A 20 N pulse at 14 s sets the 12.3 Hz mode growing: the motor command passes the 2000 N limit at 20.8 s and the plant holds the load in its safe state (exit 1)"
KA: 125.0
d1: 0.04
d2: 0.04
pipeline: 1
zoh_lead: 2.0
operator_schedule: "8 4 Gp=3.2 Gv=0.7 K=6.5 B=1.6"
pulse_force: 20.0
pulse_start: 14.0
pulse_duration: 0.01
duration: 30.0
