"""Typed errors of the point-cloud readers (all are :class:`~pivot_nav.errors.CloudError`)."""

from __future__ import annotations

from pivot_nav.errors import BagError, CloudError

__all__ = [
    "CloudFieldError",
    "CloudTopicError",
    "EmptyCloudFileError",
    "OusterUnavailableError",
    "TruncatedCloudError",
    "UnsupportedCloudFormatError",
]


class EmptyCloudFileError(CloudError):
    """The file has no bytes, or it declares no points."""


class TruncatedCloudError(CloudError):
    """The file ends before the points its header (or record size) promises."""


class CloudFieldError(CloudError):
    """A field is missing (x, y, z), has an unknown type, or an unusable layout."""


class UnsupportedCloudFormatError(CloudError):
    """Neither the extension nor the content names a format pivot-nav reads."""


class CloudTopicError(CloudError, BagError):
    """A bag lacks the requested point-cloud topic or message (lists what the bag holds)."""


class OusterUnavailableError(CloudError):
    """ouster-sdk, needed for Ouster pcap/osf recordings, is missing or does not import."""
