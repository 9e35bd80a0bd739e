description: "The paper's lift (K_A = 125, d1 = d2 = 40 ms); the controller leads F_e by half a tick to offset the motor's zero-order hold, without which the 1 kHz loop grows at +0.63 1/s (scenario paper_zoh)"
KA: 125.0
d1: 0.04
d2: 0.04
zoh_lead: 0.5
