description: "The paper's lift: K_A = 125, d1 = d2 = 40 ms, eq. 8 sampled as written"
KA: 125.0
d1: 0.04
d2: 0.04
