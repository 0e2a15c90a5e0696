"""The topic contract is complete and the README's topic table is the generated one."""
from pathlib import Path

from wmm_control import topics

README = Path(__file__).resolve().parents[2] / 'README.md'
REQUIRED = ['/wmm/touch_sensor/raw', '/wmm/tracking_error', '/wmm/joint_states', '/wmm/wheel_encoders',
            '/wmm/odom', '/wmm/arm/joint_velocity_cmd', '/wmm/base/wheel_torque_cmd', '/wmm/platform/motion',
            '/wmm/platform_error', '/diagnostics', '/clock']


def test_contract_has_every_required_topic_once():
    names = [t.name for t in topics.TOPICS]
    assert len(names) == len(set(names))
    assert set(REQUIRED) <= set(names)


def test_every_type_is_importable():
    for t in topics.TOPICS:
        cls = topics.message_class(t.type)
        assert cls.__name__ == t.type.rsplit('/', 1)[1]


def test_readme_topic_table_is_generated_from_the_contract():
    text = README.read_text()
    block = text.split(topics.README_BEGIN, 1)[1].split(topics.README_END, 1)[0].strip()
    assert block == topics.topic_table_markdown(), \
        'README topic table is stale: run python -m wmm_control.topics --update-readme README.md'
    for t in topics.TOPICS:
        assert f'`{t.name}`' in block
