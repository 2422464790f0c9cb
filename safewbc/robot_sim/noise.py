"""The stand-in's IMU noise as configuration (no MuJoCo here: run configurations import it)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class ImuNoise(BaseModel):
    """Per-axis standard deviations and biases; the biases are drawn once per seed."""

    model_config = ConfigDict(extra="forbid")
    attitude_noise: float = Field(
        0.0, ge=0, description="rad, white noise per sample and axis of the attitude filter's quaternion"
    )
    gyro_noise: float = Field(0.0, ge=0, description="rad/s, white noise per sample")
    gyro_bias: float = Field(0.0, ge=0, description="rad/s, std of the constant per-axis bias")
    accel_noise: float = Field(0.0, ge=0, description="m/s^2, white noise per sample")
    accel_bias: float = Field(0.0, ge=0, description="m/s^2, std of the constant per-axis bias")
    seed: int = 0
