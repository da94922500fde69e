# buf (tools/buf/package.json, run by `make lint`): lint proto/ and check it against the last release.
version: v2
modules:
  - path: proto
    # Snapshots of released protos, the `buf breaking` baseline (tools/proto_release.py): not linted,
    # and not part of the module (they define the same package).
    excludes:
      - proto/releases
lint:
  use:
    - STANDARD
  except:
    # The service is `DigiTact`, not `DigiTactService`: the name is in every method's path
    # (/digitact.v1.DigiTact/StreamRobotState), in health checks and in every client's stub; a rename
    # would change all of them for a suffix.
    - SERVICE_SUFFIX
    # The RPCs carry domain messages (RobotState, WrenchEstimate, Event, Segment, ...), not
    # <Rpc>Request/<Rpc>Response wrappers: streams send them by the thousand per second, and
    # RobotCommand is one message by design, relayed as sent from SendCommand to SubscribeCommands.
    - RPC_REQUEST_STANDARD_NAME
    - RPC_RESPONSE_STANDARD_NAME
    - RPC_REQUEST_RESPONSE_UNIQUE
breaking:
  use:
    - FILE
