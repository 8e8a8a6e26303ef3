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

"""All algorithm parameters in one place.

``params/schema.py`` holds the *schema* (name, type, valid range, description; its sections by layer in
``schema_left.py`` and ``schema_stereo.py``); the default
*values* live only in ``config/params.yaml`` (ROS 2 ``/**: ros__parameters:``
format, one nested mapping per section). ``load_params()`` reads that file, checks
every value against the schema and returns a frozen ``Params`` tree. The node declares
every entry of ``SCHEMA`` as a ROS parameter (dotted names, e.g. ``ccic.eta_1``).

To add a parameter: add a ``Spec`` to the right section of ``SCHEMA`` (``params/schema*.py``) and its value
to ``config/params.yaml``. Nothing else.

The modules: ``schema`` (``SCHEMA``, ``CONSOLE_SCHEMA``, ``Spec``), ``values`` (``coerce``, ``Params``,
``Section``), ``configs`` (the typed stage configs ``BinarizeConfig``, ...), ``files`` (``config_path``,
``load_params``, ``load_console_params``); import the names from the package
(``from suture_perception.params import load_params``).
"""
from .files import config_path, load_console_params, load_params, read_yaml_overrides
from .schema import CONSOLE_NODE_NAME, CONSOLE_SCHEMA, NODE_NAME, SCHEMA, Spec
from .configs import (BinarizeConfig, CalibrationConfig, CcicConfig, ConsoleConfig, ContourConfig, IpdicConfig,
                      KeypointsConfig, NodeConfig, ReconstructionConfig, ScaleConfig, ThreadConfigs, VerifyConfig)
from .values import Params, Section, coerce, config_class, make_section, validate_flat

__all__ = ["BinarizeConfig", "CalibrationConfig", "CcicConfig", "ConsoleConfig", "ContourConfig", "IpdicConfig",
           "KeypointsConfig", "NodeConfig", "ReconstructionConfig", "ScaleConfig", "ThreadConfigs", "VerifyConfig",
           "config_class", "make_section", "CONSOLE_NODE_NAME", "CONSOLE_SCHEMA", "NODE_NAME", "Params", "SCHEMA",
           "Section", "Spec", "coerce",
           "config_path", "load_console_params", "load_params", "read_yaml_overrides", "validate_flat"]
