"""Effects on what an angle sensor reads (the physics is unchanged): an offset, and an offset with a
gain error."""

from __future__ import annotations

import numpy as np

from fingerexo_cli.model.effects.base import ConstantEffect, Param, ScreenInputs, qadr_of, span_of


class SensorOffset(ConstantEffect):
    """A constant offset of an angle sensor (encoder zero), rad; the physics is unchanged."""
    name = "sensor_offset"
    kind = "channel"
    description = "angle sensor zero offset"
    params = (Param("offset_rad", "rad", -0.3, 0.3, 0.03),)
    curve_param = "offset_rad"

    def install(self, plan, location, p):
        offsets = plan.sensors.offset_rad
        offsets[location] = offsets.get(location, 0.0) + p["offset_rad"]

    def regressors(self, ctx: ScreenInputs, location, shape):
        return ctx.angle_sensitivity(location)[None]    # measured q = true q + offset: r ~ dF/dq offset


class SensorOffsetGain(SensorOffset):
    """A linear calibration error of an angle sensor: q_measured = (1 + g) q + b (offset b, rad, and a
    gain error g, e.g. a wrong encoder resolution or potentiometer span); the physics is unchanged.
    A form of ``sensor_offset`` (g = 0 is that form). Its curve is the reading's error b + g q."""
    name = "sensor_offset_gain"
    description = "angle sensor offset and gain error"
    params = (Param("offset_rad", "rad", -0.3, 0.3, 0.03), Param("gain", "-", -0.3, 0.3, 0.05))
    screened = False
    nested_start = {"gain": 0.0}

    def install(self, plan, location, p):
        super().install(plan, location, p)
        gains = plan.sensors.gain
        gains[location] = gains.get(location, 0.0) + p["gain"]

    def regressors(self, ctx: ScreenInputs, location, shape):
        sensitivity = ctx.angle_sensitivity(location)
        q = ctx.qpos[:, qadr_of(ctx.model, location)]
        return np.stack([sensitivity, sensitivity * q[:, None]])   # the reading's error b + g q ~ dF/dq (b + g q)

    def curve(self, p, grid, model, location):
        return p["offset_rad"] + p["gain"] * grid

    def curve_axis(self, visited, location):
        return span_of(visited[f"q_{location}"])
