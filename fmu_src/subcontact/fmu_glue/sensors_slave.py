"""FMI glue of the Sensors FMU: parameters -> core Sensors, inputs -> measurements.

Adds no algorithm (sampling, hold, delay, noise, bias and quantisation are ``subcontact.core.sensors``).
At t_k the outputs are the measurements for the inputs of t_k (direct feedthrough at a sample instant
with no delay; held values otherwise); doStep(t_k, h) commits the samples of t_k and draws the noise of
the next ones.
"""

from __future__ import annotations

import operator

from ..core.sensors import SensorError, SensorGroup, Sensors, SensorState
from .slave import FmuInputError, FmuParameterError, SubcontactSlave
from .specs import SENSOR_GROUPS, measured_name

__all__ = ["SensorsSlave"]


class SensorsSlave(SubcontactSlave):

    def _configure(self):
        groups = []
        try:
            for group, chans, _units, _p, _s in SENSOR_GROUPS:
                groups.append(SensorGroup(
                    name=group, channels=chans, period=self.value(f"{group}.period"),
                    delay=self.value(f"{group}.delay"),
                    noise_std=self.values([f"noise_std.{c}" for c in chans]),
                    bias=self.values([f"bias.{c}" for c in chans]),
                    quantum=self.values([f"quantum.{c}" for c in chans])))
            self.sensors = Sensors(tuple(groups), seed=self.value("seed"))
        except SensorError as exc:      # the kernel's check (sc_sensors_check): it names the FMU's variables
            raise FmuParameterError(str(exc)) from None
        idx = self._index
        chans = [c for _g, cs, *_ in SENSOR_GROUPS for c in cs]
        self._iin = [idx[c] for c in chans]
        self._get_x = operator.itemgetter(*self._iin)      # vals -> the inputs (one C call)
        self._iout = self.slots([idx[measured_name(c)] for c in chans])
        if not hasattr(self, "state"):
            self.state = self.sensors.initial_state()

    def exit_initialization_mode(self):
        if hasattr(self, "state"):
            del self.state   # a new seed / parameters: start again
        return super().exit_initialization_mode()

    def _x(self):
        return self._get_x(self._vals)

    def _compute(self):
        self.write(self._iout, self.sensors.measure(self.state, self._x()))

    def _advance(self, t, h):
        try:
            self.sensors.advance(self.state, self._x(), h)
        except SensorError as exc:
            self._failed = True
            msg = str(exc)
            for group, *_ in SENSOR_GROUPS:
                msg = msg.replace(f"sensor group '{group}': '", f"'{group}.")
            raise FmuInputError(f"{self.instance_name}: {msg}; the instance will not step") from None
        return False     # the outputs at t + h depend on the inputs then: computed when read

    def _hidden_state(self):
        return {"sensors": self.state.to_dict()} if hasattr(self, "state") else {}

    def _restore_hidden_state(self, state):
        if "sensors" in state:
            try:
                st = SensorState.from_dict(state["sensors"])
                self.sensors.check_state(st)
            except SensorError as exc:
                raise ValueError(f"'hidden.sensors': {exc}") from None
            self.state = st
