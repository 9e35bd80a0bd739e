description: "The paper's lift with the controller leading F_e by half a tick (offsets the motor's zero-order hold)"
KA: 125.0
d1: 0.04
d2: 0.04
zoh_lead: 0.5
