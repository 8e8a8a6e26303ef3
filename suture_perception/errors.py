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

"""Exception types shared by the pure core and the adapters.

``InputError`` means the caller gave bad input (CLI exit code 2, node diagnostics ERROR);
``NotFoundError`` means the input was valid but no thread was found near the clicks
(CLI exit code 1, node diagnostics WARN).
"""


class SuturePerceptionError(Exception):
    """Base class; ``str(exc)`` is always a single line meant for a human."""


class InputError(SuturePerceptionError, ValueError):
    """Malformed or inconsistent input: image, calibration, clicks, parameters, files."""


class NotFoundError(SuturePerceptionError):
    """No suture thread could be identified near the clicks."""
