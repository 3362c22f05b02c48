"""Float64 reference models of the firmware control core (same equations as
firmware/core, no quantisation) and a simple PMSM + screw motor model.

    fixmath  sin/cos, tanh, g, svpwm helpers in float
    control  PI, FOC current loop, speed loop, PID, BP-PID, reference generator
    motor    PMSM dq model of one electric cylinder (Table 1) with ADC/encoder sensing
    loop     closed-loop single-leg simulation (float controllers or the C drive via cffi)
    demo     `python -m stilldeck_emu.reference.demo`: PID vs BP-PID tracking figures
"""
