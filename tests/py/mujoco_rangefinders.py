"""Reads an exported MJCF (mjslam export-mjcf) with MuJoCo's own Python package: puts it in the
state of state.json (qpos, mocap positions), runs mj_forward and prints the rangefinders'
readings; then, from the model's own initial state, holds the wheel commands of state.json for
its number of steps and prints qpos.

usage: mujoco_rangefinders.py MODEL.xml STATE.json
"""

import json
import sys

import mujoco


def main() -> None:
    model = mujoco.MjModel.from_xml_path(sys.argv[1])
    with open(sys.argv[2]) as f:
        state = json.load(f)
    data = mujoco.MjData(model)
    data.qpos[:] = state["qpos"]
    if model.nmocap:
        data.mocap_pos[:] = state["mocap_pos"]
    mujoco.mj_forward(model, data)
    rangefinders = [
        i for i in range(model.nsensor) if model.sensor_type[i] == mujoco.mjtSensor.mjSENS_RANGEFINDER
    ]
    readings = {
        model.sensor(i).name: float(data.sensordata[model.sensor_adr[i]]) for i in rangefinders
    }

    stepped = mujoco.MjData(model)
    mujoco.mj_forward(model, stepped)
    for name, value in state["ctrl"].items():
        stepped.ctrl[model.actuator(name).id] = value
    for _ in range(state["steps"]):
        mujoco.mj_step(model, stepped)
    print(
        json.dumps(
            {
                "mujoco": mujoco.__version__,
                "timestep": model.opt.timestep,
                "readings": readings,
                "qpos_after_steps": list(stepped.qpos),
            }
        )
    )


if __name__ == "__main__":
    main()
