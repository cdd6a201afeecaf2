"""The Kubernetes manifests of config/batch/ say what they mean (issue 27).

Usage: check_batch_manifests.py REPO_ROOT

The shards' Job is an Indexed Job whose completions, parallelism and the
entrypoint's CHAIR_SHARDS agree; its pods run the image's shard entrypoint
(installed by the Containerfile) on a trial file the image holds, with the
threads of their CPU limit, into a mounted volume; the merge Job merges the
same folder from the same image and volume. Prints one line per check.
"""

import sys
from pathlib import Path

import yaml


def container(job):
    (c,) = job["spec"]["template"]["spec"]["containers"]
    return c


def mounted_under(c, job, path):
    volumes = {v["name"]: v for v in job["spec"]["template"]["spec"]["volumes"]}
    for m in c["volumeMounts"]:
        if path.startswith(m["mountPath"].rstrip("/") + "/"):
            return volumes[m["name"]]
    raise AssertionError(f"{path} is on no mounted volume")


def main() -> int:
    root = Path(sys.argv[1])
    batch = root / "config/batch"
    job = yaml.safe_load((batch / "trial-job.yaml").read_text())
    merge = yaml.safe_load((batch / "trial-merge-job.yaml").read_text())
    containerfile = (batch / "Containerfile").read_text()

    spec = job["spec"]
    assert job["kind"] == "Job" and job["apiVersion"] == "batch/v1"
    assert spec["completionMode"] == "Indexed", "the pods need JOB_COMPLETION_INDEX"
    c = container(job)
    env = {e["name"]: e for e in c["env"]}
    shards = int(env["CHAIR_SHARDS"]["value"])
    assert spec["completions"] == shards, "CHAIR_SHARDS is not the Job's completions"
    assert spec["parallelism"] <= shards
    print(f"ok Indexed Job of {shards} shards, {spec['parallelism']} at once")

    assert c["command"] == ["/usr/local/bin/chair-shard"]
    assert "tools/batch/shard /usr/local/bin/chair-shard" in containerfile
    assert "/src/config /usr/share/chair/config" in containerfile
    args = c["args"]
    assert args[0] == "trial", args
    trial = args[1]
    prefix = "/usr/share/chair/config/"
    assert trial.startswith(prefix) and (root / "config" / trial[len(prefix):]).is_file(), trial
    assert "--shard" not in args, "the entrypoint adds --shard"
    print(f"ok shards run chair-shard trial {trial[len(prefix):]}")

    threads = env["RAYON_NUM_THREADS"]["valueFrom"]["resourceFieldRef"]
    assert threads["resource"] == "limits.cpu"
    assert c["resources"]["limits"]["cpu"] == c["resources"]["requests"]["cpu"]
    print(f"ok threads from the CPU limit ({c['resources']['limits']['cpu']})")

    out = args[args.index("--out") + 1]
    volume = mounted_under(c, job, out)
    m = container(merge)
    assert m["args"] == ["trial", "merge", out], m["args"]
    assert m["image"] == c["image"], "the merge runs another image"
    assert mounted_under(m, merge, out) == volume, "the merge reads another volume"
    assert job["spec"]["template"]["spec"]["restartPolicy"] == "Never"
    print(f"ok the merge gathers {out} on volume {volume['name']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
