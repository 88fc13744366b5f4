"""The no-FES twin: the same patient, tremor and seed with the FES controller off.

A tremor protocol's reduction figures compare a run with its twin (``fes_bench.run.protocol_run``).
"""

from __future__ import annotations

import dataclasses

from fes_bench.protocol.spec import ControllerConfig, Protocol


def no_fes_twin(protocol: Protocol) -> Protocol:
    """The same protocol (same seed, same tremor, same patient drives) with no FES controller and
    no stimulator (a stimulator commanded by no controller sends no pulse: the same run)."""
    ctrl = ControllerConfig(name="none", rate_hz=protocol.controller.rate_hz, joints=protocol.controlled_joints)
    return dataclasses.replace(protocol, controller=ctrl, stimulation=None, name=protocol.name + "_no_fes")
