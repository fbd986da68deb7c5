"""Two third-party FMUs built at test time with plain pythonfmu (not robocosim's adapter).

A damped pendulum (plant: input ``tau``, outputs ``theta``, ``omega``; RK4 with
``substeps`` substeps, torque held over the step) and a PD controller (inputs ``theta``,
``omega``; output ``tau = Kp (theta_ref - theta) - Kd omega``, computed from the inputs when
read: direct feedthrough). Like most pythonfmu FMUs, their modelDescription.xml lists the
outputs without dependencies, which FMI 2.0 reads as "depends on every input": a master
cannot tell from it that the pendulum's outputs do not depend on ``tau``.

Also here: :func:`pendulum_derivatives` and :func:`pd_torque`, the same equations for a test
oracle, and :func:`write_pendulum_ssp`, an SSP written by hand as another tool would.
"""
from __future__ import annotations

import math
import zipfile
from pathlib import Path

PENDULUM_DEFAULTS = {"m": 1.0, "l": 0.5, "g": 9.81, "d": 0.1, "theta0": 0.6, "omega0": 0.0}
PD_DEFAULTS = {"Kp": 20.0, "Kd": 4.0, "theta_ref": 0.0}

# pythonfmu 0.7 releases a reference to the script's namespace at every instantiation that it
# never took (NTNU-IHB/PythonFMU#228): without the balancing Py_IncRef a second instance in
# one process crashes. Any pythonfmu 0.7 FMU that is instantiated twice needs it.
_WORKAROUND = """
import ctypes
ctypes.pythonapi.Py_IncRef(ctypes.py_object(globals()))
"""

PENDULUM_SCRIPT = '''"""A damped pendulum: m l^2 theta'' = tau - d theta' - m g l sin(theta)."""
import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
{workaround}

class Pendulum(Fmi2Slave):
    author = "a third party"
    description = "damped pendulum, RK4"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.m, self.l, self.g, self.d = {m!r}, {l!r}, {g!r}, {d!r}
        self.theta0, self.omega0 = {theta0!r}, {omega0!r}
        self.substeps = 20.0
        self.tau = 0.0
        self.state = None
        for name in ("m", "l", "g", "d", "theta0", "omega0", "substeps"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))
        self.register_variable(Real("tau", causality=Fmi2Causality.input))
        self.register_variable(Real("theta", causality=Fmi2Causality.output,
                                    getter=lambda: self._state()[0]))
        self.register_variable(Real("omega", causality=Fmi2Causality.output,
                                    getter=lambda: self._state()[1]))

    def _state(self):
        return self.state if self.state is not None else (self.theta0, self.omega0)

    def exit_initialization_mode(self):
        self.state = (self.theta0, self.omega0)

    def _f(self, theta, omega):
        inertia = self.m * self.l ** 2
        return omega, (self.tau - self.d * omega - self.m * self.g * self.l * math.sin(theta)) / inertia

    def do_step(self, current_time, step_size):
        n = max(1, int(round(self.substeps)))
        h = step_size / n
        theta, omega = self._state()
        for _ in range(n):
            k1 = self._f(theta, omega)
            k2 = self._f(theta + h / 2 * k1[0], omega + h / 2 * k1[1])
            k3 = self._f(theta + h / 2 * k2[0], omega + h / 2 * k2[1])
            k4 = self._f(theta + h * k3[0], omega + h * k3[1])
            theta += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            omega += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        self.state = (theta, omega)
        return True
'''

PD_SCRIPT = '''"""A PD controller: tau = Kp (theta_ref - theta) - Kd omega."""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
{workaround}

class PdController(Fmi2Slave):
    author = "a third party"
    description = "PD position controller"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.Kp, self.Kd, self.theta_ref = {Kp!r}, {Kd!r}, {theta_ref!r}
        self.theta = 0.0
        self.omega = 0.0
        for name in ("Kp", "Kd", "theta_ref"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))
        self.register_variable(Real("theta", causality=Fmi2Causality.input))
        self.register_variable(Real("omega", causality=Fmi2Causality.input))
        self.register_variable(Real("tau", causality=Fmi2Causality.output,
                                    getter=lambda: self.Kp * (self.theta_ref - self.theta) - self.Kd * self.omega))

    def do_step(self, current_time, step_size):
        return True
'''


def build_third_party_fmus(directory: Path) -> dict[str, Path]:
    """Build ``Pendulum.fmu`` and ``PdController.fmu`` into ``directory`` with plain pythonfmu."""
    from pythonfmu import FmuBuilder

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name, template, defaults in (("Pendulum", PENDULUM_SCRIPT, PENDULUM_DEFAULTS),
                                     ("PdController", PD_SCRIPT, PD_DEFAULTS)):
        script = directory / "src" / f"{name}.py"
        script.parent.mkdir(exist_ok=True)
        script.write_text(template.format(workaround=_WORKAROUND, **defaults))
        paths[name] = Path(FmuBuilder.build_FMU(script, dest=directory, needsExecutionTool="false"))
    return paths


def pendulum_derivatives(theta: float, omega: float, tau: float, m: float, l: float, g: float,
                         d: float) -> tuple[float, float]:
    """``(theta', omega')`` of the pendulum."""
    return omega, (tau - d * omega - m * g * l * math.sin(theta)) / (m * l**2)


def pd_torque(theta: float, omega: float, Kp: float, Kd: float, theta_ref: float) -> float:
    return Kp * (theta_ref - theta) - Kd * omega


def _flush(text: str) -> str:
    return "\n".join(line.strip() for line in text.splitlines()) + "\n"


def write_pendulum_ssp(path: Path, fmus: dict[str, Path], *, step: float, stop_time: float,
                       plant: dict[str, float], controller: dict[str, float], ssd: str | None = None,
                       extra_files: dict[str, bytes] | None = None) -> Path:
    """An SSP written by hand, as another tool writes one: the pendulum under PD control.

    Parameters go in as one inline binding (controller) and one ``.ssv`` file (plant);
    ``ssd`` replaces the generated SystemStructure.ssd text (for malformed variants).
    """
    def parameters(values: dict[str, float]) -> str:
        return "\n".join(f'<ssv:Parameter name="{k}"><ssv:Real value="{v!r}"/></ssv:Parameter>'
                         for k, v in values.items())

    ssv = _flush(f"""\
        <?xml version="1.0" encoding="UTF-8"?>
        <ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
                          version="1.0" name="case">
        <ssv:Parameters>
        {parameters(plant)}
        </ssv:Parameters>
        </ssv:ParameterSet>
        """)
    text = ssd or _flush(f"""\
        <?xml version="1.0" encoding="UTF-8"?>
        <ssd:SystemStructureDescription version="1.0" name="pendulum"
            xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
            xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
            xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
            xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations">
          <ssd:System name="loop">
            <ssd:Elements>
              <ssd:Component name="pendulum" source="resources/Pendulum.fmu">
                <ssd:Connectors>
                  <ssd:Connector name="tau" kind="input"><ssc:Real unit="N.m"/></ssd:Connector>
                  <ssd:Connector name="theta" kind="output"><ssc:Real unit="rad"/></ssd:Connector>
                  <ssd:Connector name="omega" kind="output"><ssc:Real unit="rad/s"/></ssd:Connector>
                </ssd:Connectors>
                <ssd:ParameterBindings>
                  <ssd:ParameterBinding source="parameters/pendulum.ssv"/>
                </ssd:ParameterBindings>
              </ssd:Component>
              <ssd:Component name="pd" source="resources/PdController.fmu">
                <ssd:Connectors>
                  <ssd:Connector name="theta" kind="input"><ssc:Real unit="rad"/></ssd:Connector>
                  <ssd:Connector name="omega" kind="input"><ssc:Real unit="rad/s"/></ssd:Connector>
                  <ssd:Connector name="tau" kind="output"><ssc:Real unit="N.m"/></ssd:Connector>
                </ssd:Connectors>
                <ssd:ParameterBindings>
                  <ssd:ParameterBinding>
                    <ssd:ParameterValues>
                      <ssv:ParameterSet version="1.0" name="case">
                        <ssv:Parameters>
                        {parameters(controller)}
                        </ssv:Parameters>
                      </ssv:ParameterSet>
                    </ssd:ParameterValues>
                  </ssd:ParameterBinding>
                </ssd:ParameterBindings>
              </ssd:Component>
            </ssd:Elements>
            <ssd:Connections>
              <ssd:Connection startElement="pendulum" startConnector="theta" endElement="pd" endConnector="theta"/>
              <ssd:Connection startElement="pendulum" startConnector="omega" endElement="pd" endConnector="omega"/>
              <ssd:Connection startElement="pd" startConnector="tau" endElement="pendulum" endConnector="tau"/>
            </ssd:Connections>
          </ssd:System>
          <ssd:Units>
            <ssc:Unit name="rad"><ssc:BaseUnit rad="1"/></ssc:Unit>
            <ssc:Unit name="rad/s"><ssc:BaseUnit rad="1" s="-1"/></ssc:Unit>
            <ssc:Unit name="N.m"><ssc:BaseUnit kg="1" m="2" s="-2"/></ssc:Unit>
          </ssd:Units>
          <ssd:DefaultExperiment startTime="0" stopTime="{stop_time!r}">
            <ssd:Annotations>
              <ssc:Annotation type="com.opensimulationplatform">
                <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="{step!r}"/></osp:Algorithm>
              </ssc:Annotation>
            </ssd:Annotations>
          </ssd:DefaultExperiment>
        </ssd:SystemStructureDescription>
        """)
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("SystemStructure.ssd", text)
        archive.writestr("parameters/pendulum.ssv", ssv)
        archive.write(fmus["Pendulum"], "resources/Pendulum.fmu")
        archive.write(fmus["PdController"], "resources/PdController.fmu")
        for name, data in (extra_files or {}).items():
            archive.writestr(name, data)
    return path
