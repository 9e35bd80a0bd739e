description: "Fig. 4 point p6: d1 = 0.6 s, d2 = 0.05 s at K_A = 125"
KA: 125.0
d1: 0.6
d2: 0.05
zoh_lead: 0.0
pipeline: 0
