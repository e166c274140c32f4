"""``uavtrack interface ...`` against fixed text: what ``ros2 interface`` (ros2cli jazzy) prints for the
installed common_interfaces and for a small interface package of the test's own, whose definition files
hold every kind of comment line ros2 reads in its own way. No graph: the definitions come from the ament index."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import UAVTRACK, run_uavtrack
from uavtrack_tools.introspection import interface
from uavtrack_tools.ros.interfaces import interface_path, interfaces

READING = """\
# A reading with a unit and a few comment styles
#
# [m]
##

uint8 KIND_RANGE = 0   # a range
uint8 KIND_RATE=1 #rate
float64 value # [m] metres from the base
float64 spread   #
  # an indented note, which belongs to nothing
float32\ttabbed  # tab\tseparated
string label "a#b"
"""
TRACK = """\
# A track: readings of one target

std_msgs/Header header # when and where
Reading[] readings      # newest last
Reading[<=3] recent
geometry_msgs/Point[2] corners
uint32 id # x
"""
LOCATE = "# Request\nTrack track\n---\n# Response\nbool found # whether it was found\n"
FOLLOW = "# Goal\nuint32 id\n---\n# Result\nReading last\n---\n# Feedback\nfloat64 distance # [m]\n"
BROKEN = "uint8 a\nmissing_msgs/Thing thing\nuint8 b\n"
FILES = {"msg/Reading.msg": READING, "msg/Track.msg": TRACK, "msg/Broken.msg": BROKEN, "srv/Locate.srv": LOCATE,
         "action/Follow.action": FOLLOW}
#: the package's rosidl_interfaces resource: an .idl twin and a hidden generated name too
RESOURCE = ("msg/Reading.msg\nmsg/Reading.idl\nmsg/Track.msg\nmsg/Broken.msg\nsrv/Locate.srv\nsrv/Locate_Event.msg\n"
            "action/Follow.action\n")

#: Reading's lines as a nested definition (no comments): ros2 keeps the lines it does not read as comments
#: and cuts a trailing comment at the first place its text occurs, less one character
READING_NESTED = ["#", "# [m]", "##", "uint8 KIND_RANGE = 0   #", "uint8 KIND_RATE=1", "float64 value # [m]",
                  "float64 spread   #", "  # an indented note, which belongs to nothing", "float32\ttabbed  # tab\tseparat",
                  'string label "a']
HEADER_NESTED = ["builtin_interfaces/Time stamp", "\tint32 sec", "\tuint32 nanosec", "string frame_id"]


def tabbed(lines: list[str], depth: int = 1) -> list[str]:
    return ["\t" * depth + line for line in lines]


QUATERNION_STAMPED = ["std_msgs/Header header", *tabbed(HEADER_NESTED), "Quaternion quaternion",
                      "\tfloat64 x 0", "\tfloat64 y 0", "\tfloat64 z 0", "\tfloat64 w 1"]
TRACK_SHOWN = ["# A track: readings of one target", "", "std_msgs/Header header # when and where", *tabbed(HEADER_NESTED),
               "Reading[] readings      # newest last", *tabbed(READING_NESTED), "Reading[<=3] recent",
               *tabbed(READING_NESTED), "geometry_msgs/Point[2] corners", "\tfloat64 x", "\tfloat64 y", "\tfloat64 z",
               "uint32 id # x"]
TRACK_BARE = ["std_msgs/Header header #", *tabbed(HEADER_NESTED), "Reading[] readings      #", *tabbed(READING_NESTED),
              "Reading[<=3] recent", *tabbed(READING_NESTED), "geometry_msgs/Point[2] corners", "\tfloat64 x",
              "\tfloat64 y", "\tfloat64 z", "uint32 id #"]


def text(lines: list[str]) -> str:
    return "".join(line + "\n" for line in lines)


@pytest.fixture
def demo_prefix(tmp_path, monkeypatch):
    """An install prefix with the package ``demo_interfaces`` (and ``empty_pkg``, which has no interfaces),
    ahead of the environment's own on AMENT_PREFIX_PATH; the environment for a ``uavtrack`` child."""
    index = tmp_path / "share" / "ament_index" / "resource_index"
    for package in ("demo_interfaces", "empty_pkg"):
        (index / "packages").mkdir(parents=True, exist_ok=True)
        (index / "packages" / package).write_text("")
    (index / "rosidl_interfaces").mkdir()
    (index / "rosidl_interfaces" / "demo_interfaces").write_text(RESOURCE)
    for name, content in FILES.items():
        path = tmp_path / "share" / "demo_interfaces" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(content)
    prefixes = os.pathsep.join([str(tmp_path), sys.prefix])
    monkeypatch.setenv("AMENT_PREFIX_PATH", prefixes)
    return dict(os.environ, AMENT_PREFIX_PATH=prefixes)


def show(*args: str) -> str:
    comments = "--no-comments" not in args
    return text(list(interface.show_lines(args[0], comments, "--all-comments" in args)))


def test_show_quaternion_stamped_as_ros2_prints_it():
    assert show("geometry_msgs/msg/QuaternionStamped") == text([
        "# This represents an orientation with reference coordinate frame and timestamp.", "", *QUATERNION_STAMPED])
    assert show("geometry_msgs/msg/QuaternionStamped", "--no-comments") == text(QUATERNION_STAMPED)
    assert show("geometry_msgs/msg/QuaternionStamped", "--all-comments") == text([
        "# This represents an orientation with reference coordinate frame and timestamp.", "",
        "std_msgs/Header header",
        "\t# Standard metadata for higher-level stamped data types.",
        "\t# This is generally used to communicate timestamped data",
        "\t# in a particular coordinate frame.", "",
        "\t# Two-integer timestamp that is expressed as seconds and nanoseconds.",
        "\tbuiltin_interfaces/Time stamp",
        "\t\t# This message communicates ROS Time defined here:",
        "\t\t# https://design.ros2.org/articles/clock_and_time.html", "",
        "\t\t# The seconds component, valid over all int32 values.",
        "\t\tint32 sec", "",
        "\t\t# The nanoseconds component, valid in the range [0, 1e9), to be added to the seconds component.",
        "\t\t# e.g.",
        "\t\t# The time -1.7 seconds is represented as {sec: -2, nanosec: 3e8}",
        "\t\t# The time 1.7 seconds is represented as {sec: 1, nanosec: 7e8}",
        "\t\tuint32 nanosec", "",
        "\t# Transform frame with which this data is associated.",
        "\tstring frame_id",
        "Quaternion quaternion",
        "\t# This represents an orientation in free space in quaternion form.", "",
        "\tfloat64 x 0", "\tfloat64 y 0", "\tfloat64 z 0", "\tfloat64 w 1"])


def test_show_reads_every_kind_of_comment_line_as_ros2_does(demo_prefix):
    assert show("demo_interfaces/msg/Track") == text(TRACK_SHOWN)
    assert show("demo_interfaces/msg/Track", "--no-comments") == text(TRACK_BARE)
    reading = show("demo_interfaces/msg/Reading", "--no-comments")
    assert reading == text(READING_NESTED)
    assert show("demo_interfaces/msg/Reading") == READING
    assert show("demo_interfaces/srv/Locate", "--no-comments") == text(
        ["Track track", *tabbed(TRACK_BARE), "---", "bool found #"])
    every = show("demo_interfaces/srv/Locate", "--all-comments").splitlines()
    assert every[:4] == ["# Request", "Track track", "\t# A track: readings of one target", ""]
    assert every[-3:] == ["---", "# Response", "bool found # whether it was found"]
    assert "\t\tstring label \"a#b\"" in every and "\t\t# This contains the position of a point in free space" in every
    assert show("demo_interfaces/action/Follow", "--no-comments") == text(
        ["uint32 id", "---", "Reading last", *tabbed(READING_NESTED), "---", "float64 distance # [m]"])


def test_unknown_names_are_answered_with_ros2s_messages(demo_prefix):
    missing = run_uavtrack(["interface", "show", "geometry_msgs/msg/NoSuchThing"], demo_prefix)
    share = Path(sys.prefix) / "share"
    assert missing.returncode == 1 and missing.stdout == ""
    assert missing.stderr == ("uavtrack interface show: Could not find the interface "
                              f"'{share}/geometry_msgs/msg/NoSuchThing.idl'\n")
    package = run_uavtrack(["interface", "show", "not_a_package/msg/Thing"], demo_prefix)
    assert package.returncode == 1 and package.stderr.endswith(": Unknown package 'not_a_package'\n"), package
    listing = run_uavtrack(["interface", "package", "not_a_package"], demo_prefix)
    assert listing.returncode == 1 and listing.stderr.endswith(": Unknown package 'not_a_package'\n"), listing
    name = run_uavtrack(["interface", "show", "geometry_msgs/Pose"], demo_prefix)
    assert name.returncode == 1 and name.stderr.endswith(
        ": Invalid name 'geometry_msgs/Pose'. Expected three parts separated by '/'\n"), name
    proto = run_uavtrack(["interface", "proto", "demo_interfaces/msg/Track"], demo_prefix)   # no type support
    assert proto.returncode == 1 and "No Python type support for 'demo_interfaces/msg/Track'" in proto.stderr
    # a nested type that is not installed: what was read is printed, then the error
    nested = run_uavtrack(["interface", "show", "demo_interfaces/msg/Broken"], demo_prefix)
    assert nested.returncode == 1 and nested.stdout == "uint8 a\nmissing_msgs/Thing thing\n"
    assert nested.stderr == "uavtrack interface show: Unknown package 'missing_msgs'\n", nested


def test_show_through_the_command_line_and_from_stdin(demo_prefix):
    shown = run_uavtrack(["interface", "show", "geometry_msgs/msg/QuaternionStamped", "--no-comments"], demo_prefix)
    assert shown.returncode == 0 and shown.stdout == text(QUATERNION_STAMPED), shown
    piped = subprocess.run(UAVTRACK + ["interface", "show", "-"], input="demo_interfaces/msg/Reading\n", env=demo_prefix,
                           capture_output=True, text=True, timeout=60)
    assert piped.returncode == 0 and piped.stdout == READING, piped


def test_proto_prints_the_default_message_as_yaml_in_quotes(demo_prefix):
    stamped = run_uavtrack(["interface", "proto", "geometry_msgs/msg/QuaternionStamped"], demo_prefix)
    assert stamped.returncode == 0, stamped
    assert stamped.stdout == ('"header:\n  stamp:\n    sec: 0\n    nanosec: 0\n  frame_id: \'\'\n'
                              'quaternion:\n  x: 0.0\n  y: 0.0\n  z: 0.0\n  w: 1.0\n"\n')
    assert interface.prototype("lifecycle_msgs/srv/GetState") == '"{}\n"'          # an empty request
    plan = interface.prototype("nav_msgs/srv/GetPlan", quotes=False)                 # the request of a service
    pose = ("  header:\n    stamp:\n      sec: 0\n      nanosec: 0\n    frame_id: ''\n  pose:\n    position:\n"
            "      x: 0.0\n      y: 0.0\n      z: 0.0\n    orientation:\n      x: 0.0\n      y: 0.0\n      z: 0.0\n"
            "      w: 1.0\n")
    assert plan == f"start:\n{pose}goal:\n{pose}tolerance: 0.0\n"
    imu = interface.prototype("sensor_msgs/msg/Imu", quotes=False)                  # fixed-size arrays as lists
    assert "orientation_covariance:\n- 0.0\n- 0.0\n" in imu and imu.count("\n- 0.0") == 27
    assert "d: []\n" in interface.prototype("sensor_msgs/msg/CameraInfo")           # an empty sequence


def test_list_packages_and_package(demo_prefix):
    lifecycle = run_uavtrack(["interface", "package", "lifecycle_msgs"], demo_prefix)
    assert lifecycle.returncode == 0 and lifecycle.stdout == text(
        [f"lifecycle_msgs/msg/{name}" for name in ("State", "Transition", "TransitionDescription", "TransitionEvent")]
        + [f"lifecycle_msgs/srv/{name}" for name in ("ChangeState", "GetAvailableStates", "GetAvailableTransitions",
                                                     "GetState")]), lifecycle
    assert interface.package_lines("demo_interfaces") == [
        "demo_interfaces/action/Follow", "demo_interfaces/msg/Broken", "demo_interfaces/msg/Reading",
        "demo_interfaces/msg/Track", "demo_interfaces/srv/Locate"]
    assert interface.package_lines("demo_interfaces", ("msg", "action")) == [
        "demo_interfaces/msg/Broken", "demo_interfaces/msg/Reading", "demo_interfaces/msg/Track",
        "demo_interfaces/action/Follow"]
    assert interface.package_lines("empty_pkg") == []                                # a package without interfaces
    packages = interface.packages_lines()
    assert packages == sorted(packages) and {"demo_interfaces", "geometry_msgs", "lifecycle_msgs"} <= set(packages)
    assert "empty_pkg" not in packages and "std_msgs" not in interface.packages_lines("srv")
    assert interface.packages_lines("action") == ["demo_interfaces"]
    listing = interface.list_lines()
    sections = [listing.index(title) for title in ("Messages:", "Services:", "Actions:")]
    assert sections == sorted(sections) and listing[-2:] == ["Actions:", "    demo_interfaces/action/Follow"]
    assert "    geometry_msgs/msg/QuaternionStamped" in listing[:sections[1]]
    assert "    lifecycle_msgs/srv/GetState" in listing[sections[1]:sections[2]]
    assert not any("Locate_Event" in line for line in listing)                       # hidden names
    assert interface.list_lines(("srv",))[0] == "Services:" and "Messages:" not in interface.list_lines(("srv",))


def test_definition_paths_are_found_as_rosidl_runtime_py_finds_them(demo_prefix):
    assert interface_path("demo_interfaces/msg/Reading").name == "Reading.msg"      # .msg before .idl
    assert interface_path("geometry_msgs/msg/Pose.idl").name == "Pose.idl"          # a suffix given
    with pytest.raises(ValueError, match="Must not contain '..'"):
        interface_path("geometry_msgs/../msg")
    assert interfaces(["demo_interfaces"], "msg") == {"demo_interfaces": ["msg/Broken", "msg/Reading", "msg/Track"]}


def test_each_line_is_read_as_rosidl_adapter_reads_it():
    """Every line of every installed definition: comment, trailing comment and nested type as
    rosidl_adapter's parser (which ros2 interface show reads each line with) sees them."""
    parser = pytest.importorskip("rosidl_adapter.parser")
    checked = 0
    for package, names in interfaces().items():
        for name in names:
            for raw in interface_path(f"{package}/{name}").read_text().splitlines():
                line = raw.rstrip()
                if line == "---":
                    continue
                try:
                    spec = parser.parse_message_string(package, "Name", line)
                except Exception:      # noqa: BLE001 - a line rosidl_adapter cannot read on its own
                    continue
                element = (spec.fields or spec.constants or [None])[0]
                comment = element.annotations.get("comment") if element is not None else None
                nested = None
                if spec.fields and "/" in str(spec.fields[0].type):
                    kind = str(spec.fields[0].type)
                    nested = (kind[:kind.find("[")] if spec.fields[0].type.is_array else kind).replace("/", "/msg/")
                got = interface.classify(package, line)
                expected = (bool(spec.annotations["comment"]), comment[0] if comment else None, nested)
                assert (got.comment, got.trailing, got.nested) == expected, (package, name, line)
                checked += 1
    assert checked > 1000
