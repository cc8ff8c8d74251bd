import pytest
import yaml

from fuzzyh_batch import yamlfile


def test_loads_what_pyyaml_safe_load_loads():
    text = "a: [1, 2.5, x]\nb: {c: null, d: true}\ne: '2026-12-17'\nf: 2026-12-17\n"
    assert yamlfile.safe_load(text) == yaml.safe_load(text)


def test_bad_yaml_raises_the_pure_parsers_error():
    text = "reader: {use: video\ndetector: x"
    with pytest.raises(yaml.YAMLError) as fast:
        yamlfile.safe_load(text)
    with pytest.raises(yaml.YAMLError) as pure:
        yaml.safe_load(text)
    assert str(fast.value) == str(pure.value)


def test_refuses_python_tags_as_safe_load_does():
    with pytest.raises(yaml.YAMLError):
        yamlfile.safe_load("!!python/object/apply:os.system ['true']")
