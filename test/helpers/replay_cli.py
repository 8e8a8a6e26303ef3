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

"""Child process for test_bag.py: ``suture-perception replay ...`` through ``cli.main``.

Only the ``replay`` subcommand is registered, so this test exercises the dispatcher's
real argument parsing and error handling (exit 2, one line) for ``ros/replay.py`` without
depending on the other subcommands' modules. The full CLI is covered by test_colcon.py.
"""
import sys

from suture_perception.tools import cli

cli.SUBCOMMANDS = {"replay": cli.SUBCOMMANDS["replay"]}
sys.exit(cli.main(sys.argv[1:]))
