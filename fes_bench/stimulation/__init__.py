"""The FES stimulation layer: electrodes and a stimulator between the controller and the muscles.

``Stimulator`` turns a controller's FES excitations into pulse trains per channel (electrode),
and the twitch response of a registered stimulation model (``muscles.stimulation``) of every
muscle an electrode reaches into that muscle's stimulated activation, which the engine combines
with the neural one (``fes_bench.plant.engine.total_activation``). Configured by the protocol's
``stimulation`` block (``fes_bench.protocol.stimulation``); described in ``docs/stimulation.md``.
"""

from fes_bench.stimulation.stimulator import Stimulator, channel_command_matrix, electrode_reach, no_stimulator_arguments

__all__ = ["Stimulator", "channel_command_matrix", "electrode_reach", "no_stimulator_arguments"]
