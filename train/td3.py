"""Train TD3 on a navjax scenario: `python train/td3.py --num-envs 512`. `--help` lists every flag.

The main job trains on the fast `kinematic` robot for --total-steps, then fine-tunes the same
networks, optimisers and replay on the MJCF robot's MJX `wheels` physics for --finetune-steps,
and reports held-out success on both (`--finetune-dynamics ''` trains one stage only).
"""

from navjax.cli import main

if __name__ == "__main__":
    main("td3", run_defaults={"finetune_dynamics": "wheels", "finetune_steps": 512_000})
