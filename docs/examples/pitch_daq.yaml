airspeed: 25.7
theta0: 0
mode: pitch
