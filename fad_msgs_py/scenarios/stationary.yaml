description: "The paper's operator, unchanged for 60 s (K_A = 125, d1 = d2 = 40 ms: growth -1.152 1/s at 1 kHz, stable for K_A 1 to 2812), with a 20 N pulse at 20 s: what a tracker or governor must leave alone"
KA: 125.0
d1: 0.04
d2: 0.04
pipeline: 1
zoh_lead: 2.0
pulse_force: 20.0
pulse_start: 20.0
pulse_duration: 0.01
duration: 60.0
