"""``python -m cosim schema {scenario,campaign}``: print the file's JSON Schema.

The schema is generated from the typed models that validate the files (cosim/config/models.py,
cosim/config/campaign_models.py), so it names every key, its type, default and physical bound, and
cannot drift from the loader. Point an editor's TOML language server at it to complete and check a
file (e.g. taplo: ``#:schema ./scenario.schema.json`` on a scenario's first line). Exit status 0.
"""


def add_arguments(parser):
    parser.add_argument(
        "file_kind", choices=("scenario", "campaign"), help="which file's schema to print"
    )


def main(args):
    import json

    from cosim.config.schema import json_schema

    print(json.dumps(json_schema(args.file_kind), indent=2))
    return 0
