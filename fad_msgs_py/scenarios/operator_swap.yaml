description: "At 10 s another operator takes the handles (d1 = d2 = 120 ms, G_v 0.5 s; the paper's otherwise): at the fixed K_A = 125, 1 kHz, the sampled loop's growth steps from -1.152 to +0.447 1/s, and only K_A 10.89 to 84.58 is stable for the newcomer (less augmentation, where co-contraction needs more). A 20 N pulse at 12 s sets the 2.5 Hz mode growing"
KA: 125.0
d1: 0.04
d2: 0.04
pipeline: 1
zoh_lead: 2.0
operator_schedule: "10 0 d1=0.12 d2=0.12 Gv=0.5"
pulse_force: 20.0
pulse_start: 12.0
pulse_duration: 0.01
duration: 30.0
