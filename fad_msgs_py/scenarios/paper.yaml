description: "The paper's lift (K_A = 125, d1 = d2 = 40 ms) on the pipelined loop (the plant applies the answers to its previous state); the controller leads F_e by two ticks to offset that tick and the motor's zero-order hold, without which the 1 kHz loop grows (scenario paper_zoh: same-tick loop, no lead)"
KA: 125.0
d1: 0.04
d2: 0.04
pipeline: 1
zoh_lead: 2.0
