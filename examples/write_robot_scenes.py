"""Write the scene files of scenes/robotics from the Python builders of previs.control.robots.

python examples/write_robot_scenes.py
"""

from pathlib import Path

from previs import scenefile
from previs.control import robots

HERE = Path(__file__).resolve().parent.parent / "scenes" / "robotics"

if __name__ == "__main__":
    for name, scene in robots.robot_scenes().items():
        scenefile.save(scene, HERE / name)
        print("wrote", HERE / name)
