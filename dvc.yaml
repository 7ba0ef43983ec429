# The stages of `make reproduce PROFILE=...`: `dvc repro results@PROFILE` runs what the results
# page needs, skipping each stage whose command (its budgets, from reproduce.yaml), code and
# inputs' hashes are unchanged since it last ran (dvc.lock), and rerunning only what depends on
# a change. Each stage writes into runs/reproduce/PROFILE/STAGE/, and its stage.json there records
# its command and, once done, its commit, CPU, cores and wall time (armstrike/stage.py); a stage
# killed midway goes on where it stopped when run again (`persist`: DVC leaves its folder alone):
# datasets, the detector and the trainings; a benchmark or a report starts over.
vars:
  - reproduce.yaml

stages:
  data:
    foreach: ${profiles}
    do:
      cmd: >-
        python -m armstrike.stage runs/reproduce/${key}/data --resume same --
        bash -c "python -m datagen render --out runs/reproduce/${key}/data/train --frames ${item.train_frames} --seed 11 --workers 2
        && python -m datagen render --out runs/reproduce/${key}/data/val --frames ${item.val_frames} --seed 12 --workers 2
        && python -m datagen render --out runs/reproduce/${key}/data/test --frames ${item.test_frames} --seed 13 --workers 2"
      deps:
        - kinematics
        - sim
        - datagen
        - armstrike
      outs:
        - runs/reproduce/${key}/data:
            cache: false
            persist: true

  detector:
    foreach: ${profiles}
    do:
      cmd: >-
        python -m armstrike.stage runs/reproduce/${key}/detector
        --resume "python -m vision train --resume runs/reproduce/${key}/detector/run --no-keep-epochs --no-tensorboard" --
        python -m vision train --data runs/reproduce/${key}/data/train --val runs/reproduce/${key}/data/val --out runs/reproduce/${key}/detector/run
        --epochs ${item.epochs} --batch-size ${item.batch_size} --crop 64 --no-keep-epochs --no-tensorboard
      deps:
        - kinematics
        - sim
        - datagen
        - vision
        - armstrike
        - runs/reproduce/${key}/data
      outs:
        - runs/reproduce/${key}/detector:
            cache: false
            persist: true

  aim_data:
    foreach: ${profiles}
    do:
      cmd: >-
        python -m armstrike.stage runs/reproduce/${key}/aim_data --resume same --
        bash -c "python -m datagen render --level aim --out runs/reproduce/${key}/aim_data/train --frames ${item.train_frames} --seed 41 --workers 2
        && python -m datagen render --level aim --out runs/reproduce/${key}/aim_data/val --frames ${item.val_frames} --seed 42 --workers 2"
      deps:
        - kinematics
        - sim
        - datagen
        - armstrike
      outs:
        - runs/reproduce/${key}/aim_data:
            cache: false
            persist: true

  aim_detector:
    foreach: ${profiles}
    do:
      cmd: >-
        python -m armstrike.stage runs/reproduce/${key}/aim_detector
        --resume "python -m vision train --resume runs/reproduce/${key}/aim_detector/run --no-keep-epochs --no-tensorboard" --
        python -m vision train --data runs/reproduce/${key}/aim_data/train --val runs/reproduce/${key}/aim_data/val --out runs/reproduce/${key}/aim_detector/run
        --epochs ${item.epochs} --batch-size ${item.batch_size} --crop 64 --no-keep-epochs --no-tensorboard
      deps:
        - kinematics
        - sim
        - datagen
        - vision
        - armstrike
        - runs/reproduce/${key}/aim_data
      outs:
        - runs/reproduce/${key}/aim_detector:
            cache: false
            persist: true

  detector_benchmark:
    foreach: ${profiles}
    do:
      cmd: >-
        python -m armstrike.stage runs/reproduce/${key}/detector_benchmark --
        python -m vision benchmark --detector runs/reproduce/${key}/detector/run --data runs/reproduce/${key}/data/test
        --out runs/reproduce/${key}/detector_benchmark/report --latency-repeats 10 --no-latency-onnx
      deps:
        - vision
        - armstrike
        - runs/reproduce/${key}/data
        - runs/reproduce/${key}/detector
      outs:
        - runs/reproduce/${key}/detector_benchmark:
            cache: false
            persist: true

  oracle:
    foreach: ${trainings}
    do:
      cmd: >-
        python -m armstrike.stage runs/reproduce/${item.profile}/${item.level}_oracle --resume same --
        bash -c "for s in ${item.seeds}; do d=runs/reproduce/${item.profile}/${item.level}_oracle/s\$s;
        if [ -f \$d/config.json ]; then python -m rl train --resume \$d --no-progress || exit 1;
        else python -m rl train --env ${item.env} --seed \$s --total-timesteps ${item.steps} ${item.train_args} --no-progress --out \$d || exit 1; fi; done"
      deps:
        - kinematics
        - sim
        - datagen
        - vision
        - rl
        - armstrike
      outs:
        - runs/reproduce/${item.profile}/${item.level}_oracle:
            cache: false
            persist: true

  report:
    foreach: ${trainings}
    do:
      cmd: >-
        python -m armstrike.stage runs/reproduce/${item.profile}/${item.level}_report --
        bash -c "python -m rl level-report --level ${item.level} --policies runs/reproduce/${item.profile}/${item.level}_oracle/s[0-9]*
        ${item.report_args} --no-progress --out runs/reproduce/${item.profile}/${item.level}_report/report"
      deps:
        - kinematics
        - sim
        - rl
        - armstrike
        - runs/reproduce/${item.profile}/${item.level}_oracle
      outs:
        - runs/reproduce/${item.profile}/${item.level}_report:
            cache: false
            persist: true

  perception:
    foreach: ${finetunes}
    do:
      cmd: >-
        python -m armstrike.stage runs/reproduce/${item.profile}/${item.level}_perception --resume same --
        bash -c "for s in ${item.seeds}; do d=runs/reproduce/${item.profile}/${item.level}_perception/s\$s;
        if [ -f \$d/config.json ]; then python -m rl train --resume \$d --no-progress || exit 1;
        else python -m rl train --env ${item.env} --detector runs/reproduce/${item.profile}/${item.level}_detector/run --calibration scene
        --init-from runs/reproduce/${item.profile}/${item.level}_oracle/s\$s --seed \$s --total-timesteps ${item.steps}
        ${item.train_args} --no-progress --out \$d || exit 1; fi; done"
      deps:
        - kinematics
        - sim
        - datagen
        - vision
        - rl
        - armstrike
        - runs/reproduce/${item.profile}/${item.level}_detector
        - runs/reproduce/${item.profile}/${item.level}_oracle
      outs:
        - runs/reproduce/${item.profile}/${item.level}_perception:
            cache: false
            persist: true

  perception_report:
    foreach: ${finetunes}
    do:
      cmd: >-
        python -m armstrike.stage runs/reproduce/${item.profile}/${item.level}_perception_report --
        bash -c "python -m rl level-report --level ${item.level} --detector runs/reproduce/${item.profile}/${item.level}_detector/run
        --sources tracker --calibrations scene
        --policies runs/reproduce/${item.profile}/${item.level}_oracle/s[0-9]* runs/reproduce/${item.profile}/${item.level}_perception/s[0-9]*
        ${item.report_args} --no-progress --out runs/reproduce/${item.profile}/${item.level}_perception_report/report"
      deps:
        - kinematics
        - sim
        - vision
        - rl
        - armstrike
        - runs/reproduce/${item.profile}/${item.level}_detector
        - runs/reproduce/${item.profile}/${item.level}_oracle
        - runs/reproduce/${item.profile}/${item.level}_perception
      outs:
        - runs/reproduce/${item.profile}/${item.level}_perception_report:
            cache: false
            persist: true

  tracking:
    foreach: ${profiles}
    do:
      cmd: >-
        python -m armstrike.stage runs/reproduce/${key}/tracking --
        bash -c "python -m datagen render-seq --level paper --out runs/reproduce/${key}/tracking/seq --episodes ${item.seq_episodes} --seed 3 --workers 2
        && python -m vision track-benchmark --detector runs/reproduce/${key}/detector/run --data runs/reproduce/${key}/tracking/seq --out runs/reproduce/${key}/tracking/report"
      deps:
        - kinematics
        - sim
        - datagen
        - vision
        - armstrike
        - runs/reproduce/${key}/detector
      outs:
        - runs/reproduce/${key}/tracking:
            cache: false
            persist: true

  render_benchmark:
    foreach: ${profiles}
    do:
      cmd: >-
        python -m armstrike.stage runs/reproduce/${key}/render_benchmark --
        python -m datagen benchmark --frames ${item.bench_frames} --workers 2 --out runs/reproduce/${key}/render_benchmark/bench
      deps:
        - kinematics
        - sim
        - datagen
        - armstrike
      outs:
        - runs/reproduce/${key}/render_benchmark:
            cache: false
            persist: true

  results:
    foreach: ${profiles}
    do:
      cmd: python -m rl results --profile ${key} --root runs/reproduce/${key} --out ${item.page}
      deps:
        - rl/evaluation/results_page.py
        - reproduce.yaml
        - runs/reproduce/${key}/detector_benchmark
        - runs/reproduce/${key}/aim_report
        - runs/reproduce/${key}/paper_report
        - runs/reproduce/${key}/aim_perception_report
        - runs/reproduce/${key}/tracking
        - runs/reproduce/${key}/render_benchmark
      outs:
        - ${item.page}:
            cache: false
