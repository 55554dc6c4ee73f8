#include "bstune/common.h"

namespace bstune {

namespace {

std::string Compose(const std::string& origin, const std::string& field,
                    const std::string& message) {
  std::string what;
  if (!origin.empty()) what = origin + ": ";
  if (!field.empty()) what += field + ": ";
  return what + message;
}

}  // namespace

ConfigError::ConfigError(const std::string& message)
    : std::runtime_error(message), message_(message) {}

ConfigError::ConfigError(std::string origin, std::string field, std::string message)
    : std::runtime_error(Compose(origin, field, message)),
      origin_(std::move(origin)),
      field_(std::move(field)),
      message_(std::move(message)) {}

ConfigError ConfigError::Within(std::string_view scope) const {
  if (scope.empty()) return *this;
  std::string field(scope);
  if (!field_.empty()) field += (field_.front() == '[' ? "" : ".") + field_;
  return ConfigError(origin_, std::move(field), message_);
}

ConfigError ConfigError::In(std::string_view origin) const {
  if (!origin_.empty() || origin.empty()) return *this;
  return ConfigError(std::string(origin), field_, message_);
}

}  // namespace bstune
