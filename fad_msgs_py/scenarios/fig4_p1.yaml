description: "Fig. 4 point p1: d1 = 0.0 s, d2 = 0.15 s at K_A = 125"
KA: 125.0
d1: 0.0
d2: 0.15
zoh_lead: 0.0
pipeline: 0
