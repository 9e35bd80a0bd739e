description: "Fig. 5b: K_A = 1e5, Gv = 0.3, d1 = d2 = 40 ms; stable in continuous time, at 1 kHz it grows at +543 1/s: within a second the command passes the plant's 2000 N input limit and the plant holds the load in its safe state (exit 1); --set max_force=1e12 --set max_velocity=1e5 --set max_position=1e4 --duration 3 lets it run into the end-stops"
KA: 100000.0
Gv: 0.3
d1: 0.04
d2: 0.04
end_stops: true
zoh_lead: 0.0
pipeline: 0
