"""A pitch law as it might come out of another tool: an FMI 2.0 co-simulation slave (pythonfmu).

Its variable names are the tool's own (``pitchRate``, ``gammaError``, ...), not cosim's; the
scenario's ``[controller.inputs]`` and ``[controller.outputs]`` tables map them. The law is
example 1's (a PI on the flight-path-angle error with a pitch-rate damper, a PI autothrottle),
sampled: each ``doStep(t, h)`` computes the commands from the inputs set at t, which cosim holds
over [t, t + h), and then advances the integrators by h. Inputs and outputs are deviations from
trim (the scenario's ``signals = "deviation"``).

Built by ``run.py`` with ``pythonfmu.FmuBuilder.build_FMU`` (or ``pythonfmu build -f
pitch_law_slave.py``); the FMU carries this file and runs it in an embedded Python.
"""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class PitchLaw(Fmi2Slave):
    author = "cosim examples"
    description = "PI flight-path-angle law with pitch damper and PI autothrottle (deviations)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        # Parameters (set by the scenario's [controller.parameters] before initialization).
        self.kGamma = 3.0  # elevator per FPA error, rad/rad
        self.kiGamma = 0.3  # elevator per FPA-error integral, rad/(rad s)
        self.kQ = 3.0  # elevator per pitch rate, rad/(rad/s)
        self.kSpeed = 0.05  # EPR per airspeed error, 1/(m/s)
        self.kiSpeed = 0.01  # EPR per airspeed-error integral, 1/m
        self.elevatorLimit = 0.2617993877991494  # rad: 15 deg, clip of the elevator deviation
        # Inputs, outputs and the state.
        self.pitchRate = 0.0
        self.gammaError = 0.0
        self.speedError = 0.0
        self.elevator = 0.0
        self.stabilizer = 0.0
        self.thrustCmd = 0.0
        self.gammaIntegral = 0.0
        self.speedIntegral = 0.0
        for name in ("kGamma", "kiGamma", "kQ", "kSpeed", "kiSpeed", "elevatorLimit"):
            self.register_variable(
                Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
            )
        for name in ("pitchRate", "gammaError", "speedError"):
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        for name in ("elevator", "stabilizer", "thrustCmd", "gammaIntegral"):
            self.register_variable(Real(name, causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        elevator = -(self.kGamma * self.gammaError + self.kiGamma * self.gammaIntegral)
        elevator += self.kQ * self.pitchRate
        self.elevator = min(max(elevator, -self.elevatorLimit), self.elevatorLimit)
        self.stabilizer = 0.0  # left at trim
        self.thrustCmd = self.kSpeed * self.speedError + self.kiSpeed * self.speedIntegral
        self.gammaIntegral += self.gammaError * step_size
        self.speedIntegral += self.speedError * step_size
        return True
