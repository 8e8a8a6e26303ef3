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

"""The typed, frozen stage configs: one dataclass per section of ``SCHEMA``, its fields that section's
parameters (types and meanings from the schema, values from ``config/params.yaml``).

A stage takes the configs it reads, so its inputs show in its signature: ``band_mask(r, cfg: BinarizeConfig,
...)``. ``params.binarize`` of a loaded ``Params`` tree is a ``BinarizeConfig``, built once with the tree.
"""
from dataclasses import dataclass

from .schema import CONSOLE_SCHEMA
from .values import config_class

BinarizeConfig = config_class("binarize")
ContourConfig = config_class("contour")
CcicConfig = config_class("ccic")
KeypointsConfig = config_class("keypoints")
IpdicConfig = config_class("ipdic")
ScaleConfig = config_class("scale")
ReconstructionConfig = config_class("reconstruction")
VerifyConfig = config_class("verify")
CalibrationConfig = config_class("calibration")
NodeConfig = config_class("node")
ConsoleConfig = config_class("console", CONSOLE_SCHEMA)


@dataclass(frozen=True)
class ThreadConfigs:
    """The sections that find and trace a thread in one image (a left pass, the right-tip search):
    binarisation, contour tracing, CCIC, key points and the IPdIC search settings. ``of(params)`` takes them
    from a ``Params`` tree."""

    binarize: BinarizeConfig
    contour: ContourConfig
    ccic: CcicConfig
    keypoints: KeypointsConfig
    ipdic: IpdicConfig

    @classmethod
    def of(cls, params) -> "ThreadConfigs":
        """The sections of the tree ``params``."""
        return cls(params.binarize, params.contour, params.ccic, params.keypoints, params.ipdic)


__all__ = ["BinarizeConfig", "CalibrationConfig", "CcicConfig", "ConsoleConfig", "ContourConfig", "IpdicConfig",
           "KeypointsConfig", "NodeConfig", "ReconstructionConfig", "ScaleConfig", "ThreadConfigs", "VerifyConfig"]
