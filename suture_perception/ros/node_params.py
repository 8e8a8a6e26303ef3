# Copyright 2026 suture_perception maintainers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""The node's ROS parameters: one per ``params.SCHEMA`` entry, declared with its descriptor, validated when
set and applied to the next detection.

``NodeParameters`` is a mixin of ``node.SuturePerceptionNode`` (it needs the node's queues, synchroniser,
operator and reporting).
"""
from __future__ import annotations

import collections

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult

from ..errors import InputError
from ..params import Params, SCHEMA, Spec, coerce, load_params
from .node_inputs import SIDES, load_camera_url

#: parameters that shape subscriptions and publishers: set at start-up only (read-only afterwards)
STARTUP_ONLY = frozenset({"node.image_transport", "node.output_durability"})


def parameter_descriptor(key: str, spec: Spec):
    """ROS ParameterDescriptor of one ``SCHEMA`` entry (description, range, choices)."""
    text = spec.description
    if spec.choices:
        text += f" One of: {', '.join(spec.choices)}."
    desc = ParameterDescriptor(name=key, description=text, read_only=key in STARTUP_ONLY)
    if spec.lo is not None and spec.hi is not None:
        if spec.type is int:
            desc.integer_range = [IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi), step=1)]
        elif spec.type is float:
            desc.floating_point_range = [FloatingPointRange(from_value=float(spec.lo),
                                                            to_value=float(spec.hi), step=0.0)]
    return desc


class NodeParameters:
    """Declaring, validating and applying the parameters (mixin of the node)."""

    def _declare_parameters(self) -> Params:
        defaults = load_params().flat()
        for key, value in defaults.items():
            sec, _, name = key.partition(".")
            self.declare_parameter(key, value, parameter_descriptor(key, SCHEMA[sec][name]))
        current = {key: self.get_parameter(key).value for key in defaults}
        try:
            return Params({k: coerce(k, v) for k, v in current.items()})
        except InputError as exc:
            raise InputError(f"invalid parameter override: {exc}") from None

    @staticmethod
    def _parameter_problems(parameters) -> list[str]:
        """``params.coerce`` messages for the invalid ones among ``parameters`` (ours only)."""
        reasons = []
        for param in parameters:
            sec, _, name = param.name.partition(".")
            if name and name in SCHEMA.get(sec, {}):
                try:
                    coerce(param.name, param.value)
                except InputError as exc:
                    reasons.append(str(exc))
        return reasons

    def _report_parameters(self, parameters):
        """Pre-set hook: log and report bad values, including those rclpy's descriptor range
        check rejects before the on-set callback runs; the list is passed on unchanged."""
        reasons = self._parameter_problems(parameters)
        if reasons:
            self._report("error", f"parameter rejected: {'; '.join(reasons)}", log=True)
        return parameters

    def _validate_parameters(self, parameters) -> SetParametersResult:
        reasons = self._parameter_problems(parameters)
        if reasons:
            return SetParametersResult(successful=False, reason="; ".join(reasons))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters) -> None:
        changes = {}
        for param in parameters:
            sec, _, name = param.name.partition(".")
            if name and name in SCHEMA.get(sec, {}):
                changes[f"{sec}__{name}"] = coerce(param.name, param.value)
        if not changes:
            return
        self._params = params = self._params.replace(**changes)
        p = params.node
        self._sync.slop = p.sync_slop
        self._sync.queue_size = p.sync_queue_size
        with self._lock:
            self.operator.configure(params)
            if self._frames.maxlen != p.work_queue_size:
                self._frames = collections.deque(self._frames, maxlen=p.work_queue_size)
            if self._recent.maxlen != p.pair_buffer_size:
                self._recent = collections.deque(self._recent, maxlen=p.pair_buffer_size)
        if {"node__left_camera_info_url", "node__right_camera_info_url"} & changes.keys():
            self._load_urls()
        if "node__input_rectified" in changes:
            self._calib_models = None  # the rig is rebuilt for the next pair
        if "node__mouse_click_topic" in changes:
            self._subscribe_mouse(p.mouse_click_topic)
        if "node__diagnostics_period" in changes:
            self.destroy_timer(self._diag_timer)
            self._diag_timer = self.create_timer(p.diagnostics_period,
                                                 self._guarded("diagnostics", self._publish_diagnostics))
        self.get_logger().info(f"parameters applied: {', '.join(k.replace('__', '.') for k in changes)}")

    def _load_urls(self) -> None:
        p = self._params.node
        for side, url in enumerate((p.left_camera_info_url, p.right_camera_info_url)):
            self._url_models[side] = None
            if not url:
                continue
            try:
                self._url_models[side] = load_camera_url(url)
            except InputError as exc:
                self._report("error", f"{SIDES[side]}_camera_info_url: {exc}", log=True)
