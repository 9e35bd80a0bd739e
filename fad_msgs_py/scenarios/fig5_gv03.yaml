description: "Fig. 5: K_A = 1e5, Gv = 0.3, d1 = d2 = 40 ms; diverges at any practical rate, end-stops keep it bounded"
KA: 100000.0
Gv: 0.3
d1: 0.04
d2: 0.04
end_stops: true
zoh_lead: 0.0
pipeline: 0
