"""The rows of ../shared/data/STATS.tsv that the repair benchmarks and runs select."""


def non_genus0_atlas_labels(data):
    """(file, label, chi6, filled) of every label of cobralab-atlases/ and
    debian-mricron-data/aal.nii.gz that STATS.tsv calls not genus 0 (g0 = 0), in its order."""
    rows = []
    with open(f"{data}/STATS.tsv") as stats:
        head = stats.readline().rstrip("\n").split("\t")
        col = {name: i for i, name in enumerate(head)}
        for line in stats:
            c = line.rstrip("\n").split("\t")
            f = c[col["file"]]
            if (f.startswith("cobralab-atlases/") or f == "debian-mricron-data/aal.nii.gz") and c[col["g0"]] == "0":
                rows.append((f, int(c[col["label"]]), int(c[col["chi6"]]), int(c[col["filled"]])))
    return rows
