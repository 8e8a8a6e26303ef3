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

"""The typed, frozen stage configs: one per schema section, with the schema's fields and types."""
import dataclasses
import pickle

import pytest

from suture_perception import params as P
from suture_perception.errors import InputError

pytestmark = pytest.mark.unit


def test_every_section_is_its_frozen_typed_config():
    tree = P.load_params()
    for name, specs in P.SCHEMA.items():
        cfg = getattr(tree, name)
        assert type(cfg) is P.config_class(name) and type(cfg).section == name
        assert [f.name for f in dataclasses.fields(cfg)] == list(specs)
        for key, spec in specs.items():
            assert isinstance(cfg[key], spec.type) and getattr(cfg, key) == cfg[key]
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(cfg, next(iter(specs)), None)
    assert isinstance(tree.ccic, P.CcicConfig) and isinstance(tree.verify, P.VerifyConfig)
    assert "eta_1" in P.CcicConfig.__doc__ and P.SCHEMA["ccic"]["eta_1"].description in P.CcicConfig.__doc__


def test_replace_validates_the_change_and_shares_the_other_sections():
    tree = P.load_params()
    changed = tree.replace(ccic__eta_1=tree.ccic.eta_1 + 1)
    assert changed.ccic.eta_1 == tree.ccic.eta_1 + 1 and tree.ccic.eta_1 == P.load_params().ccic.eta_1
    assert changed.binarize is tree.binarize and changed.ccic is not tree.ccic
    assert changed.flat() == {**tree.flat(), "ccic.eta_1": tree.ccic.eta_1 + 1}
    with pytest.raises(InputError, match="outside"):
        tree.replace(ccic__eta_1=-5)
    with pytest.raises(InputError, match="unknown parameter"):
        tree.replace(ccic__no_such=1)


def test_configs_pickle_and_compare_by_value():
    tree = P.load_params()
    again = pickle.loads(pickle.dumps(tree))
    assert again.flat() == tree.flat() and again.ipdic == tree.ipdic and hash(again.ipdic) == hash(tree.ipdic)
    console = P.load_console_params()
    assert isinstance(console, P.ConsoleConfig) and dict(console) == dict(pickle.loads(pickle.dumps(console)))
