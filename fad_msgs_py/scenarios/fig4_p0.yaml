description: "Fig. 4 point p0: d1 = 0.1599 s, d2 = 0.1599 s at K_A = 125"
KA: 125.0
d1: 0.1599
d2: 0.1599
zoh_lead: 0.0
pipeline: 0
