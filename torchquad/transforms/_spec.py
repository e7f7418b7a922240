"""Spec handling shared by the observation transforms."""

from __future__ import annotations

from torchrl.data import TensorSpec


def copy_spec_to_out_keys(transform, observation_spec: TensorSpec) -> TensorSpec:
    """An observation transform that writes ``out_keys`` beside its ``in_keys`` produces values of the same
    spec: copy each ``in_key``'s spec to its ``out_key`` (nothing to do when they coincide)."""
    for in_key, out_key in zip(transform.in_keys, transform.out_keys):
        if out_key != in_key:
            observation_spec[out_key] = observation_spec[in_key].clone()
    return observation_spec
