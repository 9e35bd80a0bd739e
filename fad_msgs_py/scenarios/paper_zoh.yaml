description: "The paper's lift with eq. 8 sampled as written (zero-order hold, no lead): the sampled loop is unstable at 1 kHz (+0.63 1/s) although the continuous one is stable"
KA: 125.0
d1: 0.04
d2: 0.04
zoh_lead: 0.0
pipeline: 0
